"""File-system helpers every layer writes through: an output path checked, a folder made, a file
written whole or not at all (a temporary file in the same folder, then a rename)."""

from __future__ import annotations

from .errors import InputError
from .safety import _umask, check_output_path, ensure_folder, write_files  # noqa: F401  (moved; still importable from here)


def atomic_write(path, data: str | bytes) -> list[str]:
    """Write ``data`` to ``path`` whole or not at all, replacing only a file uwcalib wrote
    (:func:`uwcalib.core.safety.write_files`: staged beside it, checked at the replace, recorded);
    returns the note of the earlier output it replaced, if any."""
    return write_files([(path, data)])


class NotInFormat(InputError):
    """A file that does not parse at all (a syntax error), as distinct from one that parses but is
    refused (an alias, a duplicated key): a reader trying several formats tries the next."""


def plain_yaml(text: str, where: str, what: str = "a YAML file"):
    """``yaml.safe_load`` of ``text``, refusing anchors and aliases (a few hundred bytes of them
    expand without bound; the files uwcalib reads have none) and a key given twice in one mapping
    (YAML readers disagree on which one wins): InputError naming ``where`` and ``what`` the file
    should be, or the duplicated key."""
    import yaml

    try:
        for event in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None):
                raise InputError(f"{where}: YAML anchors / aliases are not accepted in {what}")
        loader = yaml.SafeLoader(text)
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            _refuse_duplicated_yaml_key(node, where)
            return loader.construct_document(node)
        finally:
            loader.dispose()
    except (yaml.YAMLError, RecursionError):
        raise NotInFormat(f"{where}: not {what}") from None


def duplicated_key_error(where: str, key_path: str):
    """The InputError of a key given twice in one mapping of a file: readers disagree on which
    copy wins (PyYAML and JSON keep the last, OpenCV's FileStorage the first)."""
    return InputError(f"{where}: {key_path} is given twice (a duplicated key; readers disagree on which one wins: "
                      "keep one)")


def _refuse_duplicated_yaml_key(node, where: str) -> None:
    import yaml

    stack = [(node, "")]
    while stack:
        node, path = stack.pop()
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key, value in node.value:
                name = key.value if isinstance(key, yaml.ScalarNode) else None
                if name is not None and name in seen:
                    raise duplicated_key_error(where, path + str(name))
                seen.add(name)
                if not isinstance(value, yaml.ScalarNode):
                    stack.append((value, f"{path}{name}/"))
        elif isinstance(node, yaml.SequenceNode):
            stack.extend((item, f"{path}{k}/") for k, item in enumerate(node.value)
                         if not isinstance(item, yaml.ScalarNode))


def plain_json(text: str, where: str, what: str = "a JSON file"):
    """``json.loads`` of ``text``, refusing a key given twice in one object (``json`` keeps the
    last silently): InputError naming ``where`` and the key, or ``what`` the file should be."""
    import json

    duplicated = []

    def pairs(items):
        mapping = dict(items)
        if len(mapping) != len(items) and not duplicated:
            seen = set()
            duplicated.append((mapping, next(k for k, _ in items if k in seen or seen.add(k))))
        return mapping

    try:
        data = json.loads(text, object_pairs_hook=pairs)
    except (ValueError, RecursionError):  # JSONDecodeError, an int of 5000 digits, deep nesting
        raise NotInFormat(f"{where}: not {what}") from None
    if duplicated:
        mapping, key = duplicated[0]
        raise duplicated_key_error(where, _path_to(data, mapping) + str(key))
    return data


def _path_to(data, target) -> str:
    """``"a/b/"``: where in ``data`` the object ``target`` is ("" at the top)."""
    stack = [(data, "")]
    while stack:
        value, path = stack.pop()
        if value is target:
            return path
        if isinstance(value, dict):
            stack.extend((v, f"{path}{k}/") for k, v in value.items() if isinstance(v, (dict, list)))
        elif isinstance(value, list):
            stack.extend((v, f"{path}{k}/") for k, v in enumerate(value) if isinstance(v, (dict, list)))
    return ""


def refuse_duplicated_filestorage_key(root, where: str) -> None:
    """Refuse a key given twice in one map of an OpenCV FileStorage file (``root``: its
    ``fs.root()``): FileStorage keeps the first, PyYAML the last. A matrix's ``data`` is skipped
    whole."""
    stack = [(root, "")]
    while stack:
        node, path = stack.pop()
        if node.isMap():
            keys = node.keys()
            if len(set(keys)) != len(keys):
                seen = set()
                raise duplicated_key_error(where, path + next(k for k in keys if k in seen or seen.add(k)))
            stack.extend((node.getNode(k), f"{path}{k}/") for k in keys
                         if not (k == "data" and "dt" in keys))  # a matrix's numbers
        elif node.isSeq():
            for k in range(node.size()):
                item = node.at(k)
                if item.isMap() or item.isSeq():
                    stack.append((item, f"{path}{k}/"))
