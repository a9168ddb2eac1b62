# Search space of python -m freepistonstart.tune (Ray Tune with its Optuna searcher) around
# configs/train/ppo.yaml: config key (a dot for a section's key) -> one distribution,
#   {loguniform: [low, high]}, {uniform: [low, high]}, {randint: [low, high)} or {choice: [...]}.
# Any key train.py's config accepts may be searched; the rest stays as in --config.
ppo.learning_rate: {loguniform: [1.0e-4, 1.0e-3]}
ppo.n_epochs: {choice: [5, 10, 20]}
ppo.batch_size: {choice: [128, 256, 512]}
ppo.gamma: {uniform: [0.95, 0.999]}
ppo.gae_lambda: {uniform: [0.9, 0.99]}
ppo.clip_range: {uniform: [0.1, 0.3]}
ppo.ent_coef: {loguniform: [1.0e-6, 1.0e-2]}
