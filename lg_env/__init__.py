"""FreePistonStart: starting a free-piston linear engine-generator, as a Gymnasium benchmark."""

__version__ = "0.1.0"
