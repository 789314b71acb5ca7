"""The use cases, one function each, taking the store, the pool and the settings explicitly: register and
patch a rig, retarget, submit and run a job. The HTTP routes (``service.api``) parse, call one of these and
serialise; the CLI calls the worker tasks directly."""
