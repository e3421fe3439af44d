# CSV metrics only (no wandb): fastest, used by tests.
csv: true                    # write metrics.csv
wandb: false                 # no wandb
wandb_mode: offline          # unused
project: eama                # unused
progress_bar: true           # tqdm bar
print_every: 0               # also print a metrics line every N epochs
