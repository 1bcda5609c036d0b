"""MC-PILCO policies produced by ``python -m controllers.mcpilco.train`` (npz + json per robot; see README.md).
A package only so that the installed wheel carries them and they are read through ``importlib.resources``."""
