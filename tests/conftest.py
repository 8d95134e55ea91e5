"""Test-suite options: `--controller HOST:PORT` runs the controller conformance suite against that endpoint."""


def pytest_addoption(parser):
    parser.addoption(
        "--controller",
        default=None,
        metavar="HOST:PORT",
        help="controller endpoint for tests/conformance (default: a virtual controller on loopback); "
        "the monitor port is taken as PORT+1 unless --monitor is given",
    )
    parser.addoption("--monitor", default=None, metavar="HOST:PORT", help="monitor endpoint of --controller")
