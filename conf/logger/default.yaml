# CSV metrics in the run folder + wandb in offline mode (sync later with `wandb sync`).
csv: true                    # write metrics.csv
wandb: true                  # log to wandb
wandb_mode: offline          # offline unless you ask for online (logger=online)
project: eama                # wandb project
progress_bar: true           # tqdm bar with frames/s, ETA, reward, win rate
print_every: 0               # also print a metrics line every N epochs (0: never)
