"""adaptive-hri framework core.

The framework is a flat package of noun modules, one concept each:

* :mod:`framework.events` - the typed event contract (dataclasses <-> JSON).
* :mod:`framework.topics` - hierarchical topics with MQTT-style wildcards.
* :mod:`framework.bus` - the asyncio publish/subscribe event bus.
* :mod:`framework.transport` - how the bus reaches other processes (in-process by default).
* :mod:`framework.clock` - virtual (discrete-event) and wall clocks.
* :mod:`framework.robot` - the robot backend interface and the expressive state.
* :mod:`framework.decision` - the pluggable adaptive decision interface.
* :mod:`framework.features` - the 51-column feature schema shared by simulator and models.
* :mod:`framework.registry` - name -> plugin registries with entry-point discovery.
* :mod:`framework.yaml_loader` - safe, position-aware, bounded YAML loading.
* :mod:`framework.errors` - user-facing errors that point at ``file:line:col``.
"""

__version__ = "0.1.0"
