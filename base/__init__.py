"""The base layer every package of the project may import: atomic files and checksums, the typed config
loader and hashing, progress display, command-line plumbing (exit codes, errors), input limits, and child
processes that die with their parent.

It imports no other package of the project (tests/test_architecture.py checks). ``__all__`` lists what
other packages import from it; each name is imported on first use (:mod:`base.exports`).
"""

from __future__ import annotations

from base.exports import lazy_exports

_EXPORTS = {
    "lazy_exports": "base.exports",
    "CommandError": "base.cli",
    "EXIT_BAD_INPUT": "base.cli",
    "EXIT_FAILED": "base.cli",
    "EXIT_INTERRUPTED": "base.cli",
    "describe_os_error": "base.cli",
    "not_utf8": "base.cli",
    "parse_frames": "base.cli",
    "refuse_non_utf8": "base.cli",
    "run_guarded": "base.cli",
    "config_hash": "base.config",
    "dump_yaml": "base.config",
    "load_config": "base.config",
    "section": "base.config",
    "setting": "base.config",
    "to_plain": "base.config",
    "MAX_IMAGE_SIDE": "base.limits",
    "image_size_problem": "base.limits",
    "TEMP_FILE": "base.files",
    "TEMP_TAG": "base.files",
    "atomic_path": "base.files",
    "named_os_errors": "base.files",
    "remove_temp_files": "base.files",
    "sha256_file": "base.files",
    "temp_path_for": "base.files",
    "write_bytes_atomic": "base.files",
    "write_json_atomic": "base.files",
    "write_text_atomic": "base.files",
    "PARENT_PID_ENV": "base.lifeline",
    "die_with_parent": "base.lifeline",
    "parent_pid_from_env": "base.lifeline",
    "BAR_WIDTH": "base.progress",
    "LABEL_WIDTH": "base.progress",
    "LOG_INTERVAL_S": "base.progress",
    "Progress": "base.progress",
    "eta_text": "base.progress",
    "render_bar": "base.progress",
    "stream_is_tty": "base.progress",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
