"""``python -m torchrl_delight.study.report <sweep dir> [...] --out <dir>``."""

from torchrl_delight.study.report import main

if __name__ == "__main__":  # importing it (doctest collection) runs nothing
    main()
