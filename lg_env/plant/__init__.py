"""The free-piston plant: physics only (no Gymnasium). See :class:`lg_env.plant.model.Plant`."""
