"""Markers of the deployment tests."""


def pytest_configure(config):
    config.addinivalue_line("markers", "netns: hosts as network namespaces (root, ip netns, iptables)")
