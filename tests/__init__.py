"""The test suite, a package mirroring the source tree (tests/framework/<layer>/, tests/simulator/<part>/,
tests/actions/): test modules are named by their path, so basenames may repeat and no test folder
shadows the framework's own packages. Shared helpers: :mod:`tests.support`."""
