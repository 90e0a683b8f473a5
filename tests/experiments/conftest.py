def pytest_configure(config):
    config.addinivalue_line(
        "markers", "ray: starts a local Ray cluster (run in CI like every other test)"
    )
