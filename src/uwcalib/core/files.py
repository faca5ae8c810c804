"""File-system helpers every layer writes through: an output path checked, a folder made, a file
written whole or not at all (a temporary file in the same folder, then a rename)."""

from __future__ import annotations

from .safety import _umask, check_output_path, ensure_folder, write_files  # noqa: F401  (moved; still importable from here)


def atomic_write(path, data: str | bytes) -> list[str]:
    """Write ``data`` to ``path`` whole or not at all, replacing only a file uwcalib wrote
    (:func:`uwcalib.core.safety.write_files`: staged beside it, checked at the replace, recorded);
    returns the note of the earlier output it replaced, if any."""
    return write_files([(path, data)])


def plain_yaml(text: str, where: str, what: str = "a YAML file"):
    """``yaml.safe_load`` of ``text``, refusing anchors and aliases (a few hundred bytes of them
    expand without bound; the files uwcalib reads have none): InputError naming ``where`` and
    ``what`` the file should be."""
    import yaml

    from .errors import InputError

    try:
        for event in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None):
                raise InputError(f"{where}: YAML anchors / aliases are not accepted in {what}")
        return yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError):
        raise InputError(f"{where}: not {what}") from None
