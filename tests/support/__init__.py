"""Helpers shared by the test suite (imported as ``tests.support.<module>``): a real Mosquitto
broker, the NAOqi stand-in robot, planner doubles, console clients, model data and hostile model
files, the schema check and the repository paths. Fixtures built on them live in the
``conftest.py`` files beside the tests that use them."""
