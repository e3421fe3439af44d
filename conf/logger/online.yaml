# CSV + wandb online (needs a login and network).
csv: true                    # write metrics.csv
wandb: true                  # log to wandb
wandb_mode: online           # stream to wandb.ai
project: eama                # wandb project
progress_bar: true           # tqdm bar
print_every: 0               # also print a metrics line every N epochs
