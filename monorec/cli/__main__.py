"""``python -m monorec.cli``: the ``monorec`` command (what torchrun runs on each rank of ``monorec train``)."""

from monorec.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
