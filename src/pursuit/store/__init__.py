"""A run's files on disk: checkpoints and model files (:mod:`.checkpoint`), and the
provenance that names the code and the machine a run came from (:mod:`.provenance`)."""
