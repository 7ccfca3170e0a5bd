/* The SGA kernel in C (the greedy baseline, the selector's rollouts): the float operations of
 * sga_numpy.run, in the same order.
 *
 * run() assigns, for each heuristic code it is given (1..4 for H1..H4), exactly the paths the
 * numpy kernel (sga_numpy.run) and the book SGA assign: every detour row is
 * (a + b) - c as numpy computes it, the least detours are exact minimums, each step's winner
 * is the first best bid in agent-then-task order, and a bid must be positive. The build adds
 * -ffp-contract=off, so no multiply-add is fused. Every buffer's type and length is checked
 * here, and the GIL is released while the rollouts run.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    Py_ssize_t n, m;
    double eps;
    const double *dst, *dte, *dtt, *row0, *gain, *dist_se, *energy, *epd;
    const uint8_t *has_end;
} Problem;

typedef struct {
    double *pool;      /* detour rows, m each; an agent's rows are the pool rows its `od` lists */
    Py_ssize_t used, size, limit;
    double *d;         /* (n, m) each agent's least detour per task, exact for tasks it may win */
    double *length;    /* (n) each agent's path length */
    Py_ssize_t *od;    /* per agent, its pool rows in path order (row s: between stops s-1 and s) */
    Py_ssize_t *best_t;
    double *best_v;    /* (n) each agent's best score when last looked at, and its task */
    Py_ssize_t *stale; /* (m) tasks whose only least row was replaced */
    uint8_t *taken;    /* (m) */
} Work;

static void work_free(Work *w) {
    free(w->pool);
    free(w->d);
    free(w->length);
    free(w->od);
    free(w->best_t);
    free(w->best_v);
    free(w->stale);
    free(w->taken);
    memset(w, 0, sizeof(*w));
}

/* The index of a new pool row, or -1 when memory ran out (the pool may move). */
static Py_ssize_t new_row(Work *w, Py_ssize_t m) {
    if (w->used == w->size) {
        Py_ssize_t size = w->size * 2 < w->limit ? w->size * 2 : w->limit;
        if (size <= w->size) return -1; /* never: an agent's first win and each win add one row */
        double *pool = realloc(w->pool, (size_t)size * (size_t)m * sizeof(double));
        if (pool == NULL) return -1;
        w->pool = pool;
        w->size = size;
    }
    return w->used++;
}

/* The first best entry of a row (numpy's argmax). */
static void row_best(const double *row, Py_ssize_t m, Py_ssize_t *t_out, double *v_out) {
    Py_ssize_t bt = 0;
    double bv = row[0];
    for (Py_ssize_t t = 1; t < m; t++) {
        if (row[t] > bv) {
            bv = row[t];
            bt = t;
        }
    }
    *t_out = bt;
    *v_out = bv;
}

/* One rollout under heuristic code h (1..4). raw: (n, m) the scores with empty paths, -inf where
 * no bid is possible; paths: agent i's path at offset[i], room[i] = min(capacity, m) long at most,
 * plen[i] long. An agent without room never bids, whatever raw says. 0, or -1 out of memory. */
static int rollout(const Problem *p, Work *w, int h, double *raw, int64_t *paths,
                   const Py_ssize_t *offset, const Py_ssize_t *room, int64_t *plen) {
    const Py_ssize_t n = p->n, m = p->m;
    const double eps = p->eps;
    w->used = 0;
    memcpy(w->d, p->row0, (size_t)(n * m) * sizeof(double));
    memcpy(w->length, p->dist_se, (size_t)n * sizeof(double));
    memset(w->taken, 0, (size_t)m);
    for (Py_ssize_t i = 0; i < n; i++) {
        plen[i] = 0;
        if (room[i] < 1)
            for (Py_ssize_t t = 0; t < m; t++) raw[i * m + t] = -INFINITY;
        row_best(raw + i * m, m, &w->best_t[i], &w->best_v[i]);
    }
    for (;;) {
        /* The step's winner: the highest cached best that is still exact, the lowest agent first.
         * A cache is an upper bound (a row only loses tasks between its agent's wins) and exact
         * while its task is still there, since it was the row's first best. */
        Py_ssize_t i;
        for (;;) {
            i = 0;
            double bv = w->best_v[0];
            for (Py_ssize_t a = 1; a < n; a++) {
                if (w->best_v[a] > bv) {
                    bv = w->best_v[a];
                    i = a;
                }
            }
            if (!(bv > 0)) return 0;
            if (raw[i * m + w->best_t[i]] == bv) break;
            row_best(raw + i * m, m, &w->best_t[i], &w->best_v[i]);
        }
        const Py_ssize_t j = w->best_t[i], k = (Py_ssize_t)plen[i];
        int64_t *path = paths + offset[i];
        Py_ssize_t *od = w->od + offset[i] + i; /* k + 1 rows, room for room[i] + 1 */
        if (k == 0) {
            Py_ssize_t r = new_row(w, m);
            if (r < 0) return -1;
            memcpy(w->pool + r * m, p->row0 + i * m, (size_t)m * sizeof(double));
            od[0] = r;
        }
        const Py_ssize_t r1_at = new_row(w, m);
        if (r1_at < 0) return -1;
        double *pool = w->pool;

        /* The first best position, in path order; the path grows by that row's detour. */
        Py_ssize_t pos = 0;
        double low_j = pool[od[0] * m + j];
        for (Py_ssize_t s = 1; s <= k; s++) {
            double v = pool[od[s] * m + j];
            if (v < low_j) {
                low_j = v;
                pos = s;
            }
        }
        const Py_ssize_t slot = od[pos];
        w->length[i] += pool[slot * m + j];

        /* The row out of j, into a new pool row. */
        const double *dj = p->dtt + j * m;
        double *r1 = pool + r1_at * m;
        if (pos < k) {
            const Py_ssize_t nxt = (Py_ssize_t)path[pos];
            const double *dn = p->dtt + nxt * m, c = dj[nxt];
            for (Py_ssize_t t = 0; t < m; t++) r1[t] = (dj[t] + dn[t]) - c;
        } else if (p->has_end[i]) {
            const double *de = p->dte + i * m, c = de[j];
            for (Py_ssize_t t = 0; t < m; t++) r1[t] = (dj[t] + de[t]) - c;
        } else { /* an open path's last leg leads nowhere */
            memcpy(r1, dj, (size_t)m * sizeof(double));
        }

        /* The row into j, over the replaced row; the least detours fold both new rows in. */
        const double *from;
        double direct;
        if (pos) {
            from = p->dtt + path[pos - 1] * m;
            direct = from[j];
        } else {
            from = p->dst + i * m;
            direct = from[j];
        }
        w->taken[j] = 1;
        double *r0 = pool + slot * m, *d = w->d + i * m;
        const double *g = p->gain + i * m;
        Py_ssize_t n_stale = 0;
        for (Py_ssize_t t = 0; t < m; t++) {
            const double old = r0[t], v = (from[t] + dj[t]) - direct;
            r0[t] = v;
            if (w->taken[t] || !(g[t] > -INFINITY)) continue; /* never bid on again: d unused */
            const double low = v < r1[t] ? v : r1[t];
            if (old == d[t] && low > d[t]) w->stale[n_stale++] = t;
            else if (low < d[t]) d[t] = low;
        }
        memmove(path + pos + 1, path + pos, (size_t)(k - pos) * sizeof(int64_t));
        path[pos] = (int64_t)j;
        memmove(od + pos + 2, od + pos + 1, (size_t)(k - pos) * sizeof(Py_ssize_t));
        od[pos + 1] = r1_at;
        plen[i] = k + 1;
        for (Py_ssize_t q = 0; q < n_stale; q++) {
            const Py_ssize_t t = w->stale[q];
            double v = pool[od[0] * m + t];
            for (Py_ssize_t s = 1; s <= k + 1; s++) {
                const double x = pool[od[s] * m + t];
                if (x < v) v = x;
            }
            d[t] = v;
        }

        for (Py_ssize_t a = 0; a < n; a++) raw[a * m + j] = -INFINITY; /* task j is gone for everyone */

        /* The winner's new scores (sga_numpy.run's arithmetic). */
        double *row = raw + i * m;
        if (k + 1 >= room[i]) { /* the capacity, or every task: the same stop */
            for (Py_ssize_t t = 0; t < m; t++) row[t] = -INFINITY;
            w->best_t[i] = 0;
            w->best_v[i] = -INFINITY;
            continue;
        }
        const double e = p->epd[i], left = p->energy[i] - e * w->length[i];
        const int budgeted = isfinite(p->energy[i]);
        const double over = left > eps ? left : eps; /* Python's max(left, EPS): the same value */
        for (Py_ssize_t t = 0; t < m; t++) {
            if (w->taken[t] || !(g[t] > -INFINITY)) {
                row[t] = -INFINITY;
                continue;
            }
            const double de = d[t] * e;
            double s;
            if (h == 1) s = g[t] - de;
            else if (h == 2) s = g[t];
            else if (h == 3) s = g[t] / (de < eps ? eps : de);
            else {
                s = g[t] - de;
                if (budgeted) s = s / over;
            }
            if (budgeted && de > left) s = -INFINITY;
            row[t] = s;
        }
        row_best(row, m, &w->best_t[i], &w->best_v[i]);
    }
}

/* A C-contiguous buffer of `count` items (any number when count < 0) of one of the given
 * formats; 0, or -1 with an error set. */
static int take(PyObject *obj, Py_buffer *view, const char *formats, Py_ssize_t itemsize, Py_ssize_t count,
                int writable, const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) return -1;
    const char *f = view->format ? view->format : "B";
    if (*f == '<' || *f == '=' || *f == '@') f++;
    if (view->itemsize != itemsize || strlen(f) != 1 || strchr(formats, *f) == NULL ||
        (count >= 0 && view->len != itemsize * count)) {
        if (count >= 0)
            PyErr_Format(PyExc_ValueError, "_sga.run: %s must be %zd contiguous items of format %s", name, count,
                         formats);
        else
            PyErr_Format(PyExc_ValueError, "_sga.run: %s must be contiguous items of format %s", name, formats);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

#define N_BUF 14

static PyObject *run(PyObject *self, PyObject *args) {
    (void)self;
    Py_ssize_t n, m;
    double eps;
    PyObject *o[N_BUF];
    if (!PyArg_ParseTuple(args, "nndOOOOOOOOOOOOOO:run", &n, &m, &eps, &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12], &o[13]))
        return NULL;
    if (n < 1 || m < 1) {
        PyErr_SetString(PyExc_ValueError, "_sga.run: n and m must be at least 1");
        return NULL;
    }
    Py_buffer b[N_BUF];
    int held = 0;
    PyObject *result = NULL;
    Work w;
    memset(&w, 0, sizeof(w));
    Py_ssize_t *offset = NULL, *room = NULL;
    /* codes (L), then the problem, then raw (L n m), paths (L total), plen (L n) */
    if (take(o[0], &b[0], "lq", 8, -1, 0, "codes") < 0) return NULL;
    held = 1;
    const Py_ssize_t lanes = b[0].len / 8;
    const int64_t *codes = b[0].buf;
    for (Py_ssize_t l = 0; l < lanes; l++) {
        if (codes[l] < 1 || codes[l] > 4) {
            PyErr_SetString(PyExc_ValueError, "_sga.run: a heuristic code must be 1..4");
            goto done;
        }
    }
    struct {
        const char *name, *formats;
        Py_ssize_t itemsize, count;
        int writable;
    } spec[N_BUF - 1] = {
        {"dist_st", "d", 8, n * m, 0}, {"dist_te", "d", 8, n * m, 0}, {"dist_tt", "d", 8, m * m, 0},
        {"row0", "d", 8, n * m, 0},    {"gain", "d", 8, n * m, 0},    {"dist_se", "d", 8, n, 0},
        {"energy", "d", 8, n, 0},      {"epd", "d", 8, n, 0},         {"capacity", "lq", 8, n, 0},
        {"has_end", "B?", 1, n, 0},    {"raw", "d", 8, lanes * n * m, 1}, {"paths", "lq", 8, -1, 1},
        {"plen", "lq", 8, lanes * n, 1},
    };
    offset = malloc((size_t)n * sizeof(Py_ssize_t));
    room = malloc((size_t)n * sizeof(Py_ssize_t));
    if (!offset || !room) {
        PyErr_NoMemory();
        goto done;
    }
    Py_ssize_t total = 0;
    for (int q = 0; q < N_BUF - 1; q++) {
        if (q == 11) { /* paths: each agent's room, min(capacity, m) tasks, in every lane */
            const int64_t *cap = b[9].buf;
            for (Py_ssize_t i = 0; i < n; i++) {
                offset[i] = total;
                room[i] = cap[i] < 0 ? 0 : (cap[i] < m ? (Py_ssize_t)cap[i] : m);
                total += room[i];
            }
            spec[q].count = lanes * total;
        }
        if (take(o[q + 1], &b[q + 1], spec[q].formats, spec[q].itemsize, spec[q].count, spec[q].writable,
                 spec[q].name) < 0)
            goto done;
        held++;
    }
    Problem p = {n, m, eps, b[1].buf, b[2].buf, b[3].buf, b[4].buf, b[5].buf, b[6].buf, b[7].buf, b[8].buf,
                 b[10].buf};
    const Py_ssize_t rows_max = (n < m ? n : m) + m;
    w.limit = rows_max;
    w.size = 2 * (n < m ? n : m) + 2 < rows_max ? 2 * (n < m ? n : m) + 2 : rows_max;
    w.pool = malloc((size_t)w.size * (size_t)m * sizeof(double));
    w.d = malloc((size_t)(n * m) * sizeof(double));
    w.length = malloc((size_t)n * sizeof(double));
    w.od = malloc((size_t)(total + n) * sizeof(Py_ssize_t));
    w.best_t = malloc((size_t)n * sizeof(Py_ssize_t));
    w.best_v = malloc((size_t)n * sizeof(double));
    w.stale = malloc((size_t)m * sizeof(Py_ssize_t));
    w.taken = malloc((size_t)m);
    if (!w.pool || !w.d || !w.length || !w.od || !w.best_t || !w.best_v || !w.stale || !w.taken) {
        PyErr_NoMemory();
        goto done;
    }
    int failed = 0;
    double *raw = b[11].buf;
    int64_t *paths = b[12].buf, *plen = b[13].buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t l = 0; l < lanes && !failed; l++)
        failed = rollout(&p, &w, (int)codes[l], raw + l * n * m, paths + l * total, offset, room, plen + l * n);
    Py_END_ALLOW_THREADS
    if (failed) {
        PyErr_NoMemory();
        goto done;
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    work_free(&w);
    free(offset);
    free(room);
    for (int q = 0; q < held; q++) PyBuffer_Release(&b[q]);
    return result;
}

static PyMethodDef methods[] = {
    {"run", run, METH_VARARGS,
     "run(n, m, eps, codes, dist_st, dist_te, dist_tt, row0, gain, dist_se, energy, epd, capacity, has_end,"
     " raw, paths, plen): SGA rollouts, one per heuristic code (1..4), into paths and plen."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_sga", "The selector's SGA rollouts in C.", -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__sga(void) { return PyModule_Create(&module); }
