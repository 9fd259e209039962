"""``python -m us_train.bc`` / ``torchrun -m us_train.bc``: behaviour cloning (train/bc.py)."""

from us_train.train.bc import main

if __name__ == "__main__":
    main()
