"""fondue's version, in a module of its own: the package's ``__init__`` re-exports the API
lazily, and the modules below the API that need the version (the logs' metadata, the robot
self-check) import it from here, not from the package, so that no import cycle runs through
the package's ``__init__``."""

__version__ = "0.1.0"
