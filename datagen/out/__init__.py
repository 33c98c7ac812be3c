"""OUT, the ``build-masks`` output folder: its file names (:mod:`datagen.out.names`), and the readers and writers
of its files, one module per kind (docs/mask-layout.md)."""
