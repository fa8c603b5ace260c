"""Security: packs and knowledge-base files never execute code, paths stay inside packs, SQL is bound.

A source scan (Python's ast, not a regex) checks the whole library for unpickling, unsafe YAML,
``eval`` and SQL built by string formatting; behaviour tests hand it hostile files whose payload
would create a marker file if any code ran.
"""

from __future__ import annotations

import ast
import io
import os
import shutil
import sqlite3
import time
from pathlib import Path

import numpy as np
import pytest
import sqlalchemy as sa

import gxprob as gx
from gxprob.errors import FileFormatError, KnowledgeBaseError, PackError
from gxprob.knowledge import read_pack, schema

LIBRARY = Path(gx.__file__).resolve().parent
ROOT = LIBRARY.parent

FORBIDDEN_MODULES = {
    "pickle",
    "cPickle",
    "_pickle",
    "dill",
    "cloudpickle",
    "shelve",
    "marshal",
    "joblib",
}
FORBIDDEN_CALLS = {
    "eval",
    "exec",
    "compile",
    "yaml.unsafe_load",
    "yaml.full_load",
    "yaml.unsafe_load_all",
    "yaml.full_load_all",
    "os.system",
    "os.popen",
    "pd.read_pickle",
    "pandas.read_pickle",
    "np.fromfile",
}
SQL_CALLS = {"execute", "exec_driver_sql", "executescript", "executemany", "text"}


def _dotted(node: ast.AST) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{_dotted(node.value)}.{node.attr}"
    return ""


def _keyword(call: ast.Call, name: str) -> ast.AST | None:
    return next((k.value for k in call.keywords if k.arg == name), None)


def _is_formatted(node: ast.AST) -> bool:
    """A string built at the call site: an f-string, ``%``, ``+`` or ``.format()``."""
    if isinstance(node, ast.JoinedStr):
        return True
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Mod | ast.Add):
        return True
    return isinstance(node, ast.Call) and _dotted(node.func).endswith(".format")


def unsafe_constructs(source: str, filename: str) -> list[str]:
    """Every construct of ``source`` that could run code from data or inject SQL."""
    found = []
    for node in ast.walk(ast.parse(source, filename)):
        where = f"{filename}:{getattr(node, 'lineno', '?')}"
        if isinstance(node, ast.Import | ast.ImportFrom):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
            )
            found += [
                f"{where}: imports {n}" for n in names if n.split(".")[0] in FORBIDDEN_MODULES
            ]
        if not isinstance(node, ast.Call):
            continue
        name = _dotted(node.func)
        if name in FORBIDDEN_CALLS:
            found.append(f"{where}: calls {name}")
        if name in {"np.load", "numpy.load"}:
            flag = _keyword(node, "allow_pickle")
            if not (isinstance(flag, ast.Constant) and flag.value is False):
                found.append(f"{where}: np.load without allow_pickle=False")
        if name in {"yaml.load", "yaml.load_all"}:
            loader = _dotted(_keyword(node, "Loader") or ast.Name(""))
            # yaml's safe loaders, or a subclass named for one (packs' _NoAliasSafeLoader)
            if not loader.split(".")[-1].endswith("SafeLoader"):
                found.append(f"{where}: {name} without a SafeLoader (use yaml.safe_load)")
        if name in {"torch.load"}:
            flag = _keyword(node, "weights_only")
            if not (isinstance(flag, ast.Constant) and flag.value is True):
                found.append(f"{where}: torch.load without weights_only=True")
        if name.split(".")[-1] in {"run", "call", "check_call", "check_output", "Popen"}:
            shell = _keyword(node, "shell")
            if isinstance(shell, ast.Constant) and shell.value is True:
                found.append(f"{where}: subprocess with shell=True")
        if name.split(".")[-1] in SQL_CALLS and node.args and _is_formatted(node.args[0]):
            found.append(f"{where}: SQL built by string formatting in {name}(); bind parameters")
    return found


def test_the_scan_catches_what_it_looks_for():
    bad = """
import pickle
from dill import loads
np.load(f)
np.load(f, allow_pickle=True)
yaml.load(text)
yaml.load(text, Loader=yaml.Loader)
yaml.unsafe_load(text)
torch.load(path)
eval(s)
conn.execute(f"SELECT * FROM t WHERE name = '{name}'")
conn.exec_driver_sql("DELETE FROM t WHERE id = %s" % i)
sa.text("SELECT " + column)
cur.execute("SELECT {}".format(x))
subprocess.run(cmd, shell=True)
"""
    flagged = {int(p.split(":")[1]) for p in unsafe_constructs(bad, "bad.py")}
    assert flagged == set(range(2, len(bad.splitlines()) + 1))  # every line but the blank first
    good = """
np.load(f, allow_pickle=False)
yaml.safe_load(text)
yaml.load(text, Loader=yaml.SafeLoader)
torch.load(path, weights_only=True)
conn.execute(sa.select(t).where(t.c.name == name))
conn.exec_driver_sql(_CONSTANT)
"""
    assert unsafe_constructs(good, "good.py") == []


def test_the_library_never_unpickles_evaluates_or_formats_sql():
    problems = []
    for path in sorted(LIBRARY.rglob("*.py")):
        if "_kb" in path.relative_to(LIBRARY).parts:
            continue
        problems += unsafe_constructs(path.read_text(), str(path.relative_to(ROOT)))
    assert problems == []


# -- behaviour --------------------------------------------------------------------------------------
class Boom:
    """Unpickling this runs ``touch <marker>``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def pickled_npz(marker: Path) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, points=np.array([Boom(marker)] * 3, dtype=object))
    return buf.getvalue()


def test_sql_metacharacters_in_names_are_stored_verbatim(location, can):
    _, url = location
    evil_object = "x'); DROP TABLE gx_events; --"
    evil_task = "pour'; DELETE FROM gx_demonstrations WHERE '1'='1"
    evil_source = "src\"; UPDATE gx_meta SET value='0' --"
    with gx.KnowledgeBase.open(url) as kb:
        kb.observe(can, evil_object)
        kb.teach(
            gx.Demonstration(task=evil_task, object=evil_object, grasp=0.5, source=evil_source)
        )
        with kb._store.read() as conn:
            assert set(sa.inspect(conn).get_table_names()) >= schema.TABLE_NAMES
            assert conn.execute(sa.select(schema.objects.c.name)).scalars().all() == [evil_object]
            assert conn.execute(sa.select(schema.tasks.c.name)).scalars().all() == [evil_task]
        (demo,) = kb.demonstrations(evil_task)
        assert (demo["object"], demo["source"]) == (evil_object, evil_source)
        assert kb.object(evil_object).name == evil_object
        assert [e.kind for e in kb.history()] == ["observe", "teach"]
        assert kb.verify() == []
    with gx.KnowledgeBase.open(url) as kb:  # the schema version was not rewritten
        assert kb.tasks() == [evil_task]


def test_a_pickled_view_inside_a_knowledge_base_file_never_runs(tmp_path, can):
    path, marker = tmp_path / "kb.sqlite", tmp_path / "pwned"
    with gx.KnowledgeBase.open(path) as kb:
        kb.observe(can, "can")
    con = sqlite3.connect(path)
    con.execute("UPDATE gx_views SET cloud = ?", (pickled_npz(marker),))
    con.commit()
    con.close()
    with gx.KnowledgeBase.open(path) as kb:
        with pytest.raises(FileFormatError, match="npz"):
            kb.view("can")
        # the models never read the stored clouds; verify() finds the bytes changed, unread
        assert kb.verify() == [
            "view 1: its cloud differs from the digest its observe event recorded (the stored "
            "bytes changed)"
        ]
    assert not marker.exists()


def test_a_pickled_cloud_file_never_runs(tmp_path):
    marker = tmp_path / "pwned"
    (tmp_path / "cloud.npz").write_bytes(pickled_npz(marker))
    with pytest.raises(FileFormatError):
        gx.PointCloud.from_file(tmp_path / "cloud.npz")
    (tmp_path / "cloud.npy").write_bytes(pickled_npz(marker))
    with pytest.raises(FileFormatError, match="extension"):
        gx.PointCloud.from_file(tmp_path / "cloud.npy")
    assert not marker.exists()


@pytest.fixture
def pack(tmp_path):
    dest = tmp_path / "pack"
    shutil.copytree(ROOT / "kb" / "paper2014", dest)
    return dest


@pytest.mark.parametrize(
    "text",
    [
        "!!python/object/apply:os.system ['touch {marker}']\n",
        "format: gxprob-pack/1\nname: !!python/object/apply:os.system ['touch {marker}']\n",
        "format: gxprob-pack/1\nobjects: !!python/object/new:subprocess.Popen [['touch', '{marker}']]\n",
        "!!python/name:os.system\n",
    ],
)
def test_pack_yaml_with_python_tags_never_runs(pack, tmp_path, text):
    marker = tmp_path / "pwned"
    (pack / "pack.yaml").write_text(text.replace("{marker}", str(marker)))
    with pytest.raises(PackError):
        read_pack(pack)
    assert not marker.exists()


def test_a_view_symlinked_out_of_the_pack_is_refused(pack, tmp_path):
    outside = tmp_path / "secret.npz"
    shutil.copy(next((pack / "views").glob("*.npz")), outside)
    first = next((pack / "views").glob("*.npz"))
    first.unlink()
    first.symlink_to(outside)
    with pytest.raises(PackError, match="leaves the pack"):
        read_pack(pack)


SECRET = "the-secret-token-7f3a"


def _refused_fast(pack, match: str) -> str:
    """read_pack's PackError message, checked to come within 1 s."""
    start = time.perf_counter()
    with pytest.raises(PackError, match=match) as caught:
        read_pack(pack)
    assert time.perf_counter() - start < 1.0
    return str(caught.value)


def test_a_pack_yaml_symlinked_to_a_secret_is_refused_without_its_content(pack, tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text(f"password: {SECRET}\n: : not yaml [\n")
    (pack / "pack.yaml").unlink()
    (pack / "pack.yaml").symlink_to(secret)
    said = _refused_fast(pack, "link out of the pack")
    assert "pack.yaml" in said and SECRET not in said


def test_a_malformed_pack_yaml_is_named_without_its_content(pack):
    (pack / "pack.yaml").write_text(f"format: gxprob-pack/1\nname: [{SECRET}\n  : x: y\n")
    said = _refused_fast(pack, "not valid YAML")
    assert "pack.yaml" in said and SECRET not in said and "line" in said


def test_a_huge_sparse_pack_yaml_is_refused_before_it_is_read(pack):
    with (pack / "pack.yaml").open("r+b") as f:
        f.truncate(3 << 30)  # 3 GiB, sparse: a read would take it whole
    said = _refused_fast(pack, "larger than")
    assert str(3 << 30) in said


def test_yaml_aliases_are_refused(pack):
    laughs = ["format: gxprob-pack/1", 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol"]']
    for k in range(1, 9):  # each level nine times the last: 9^8 strings if expanded
        laughs.append(f"{chr(97 + k)}: &{chr(97 + k)} [{', '.join(['*' + chr(96 + k)] * 9)}]")
    (pack / "pack.yaml").write_text("\n".join(laughs) + "\n")
    said = _refused_fast(pack, "may not use aliases")
    assert "line 3" in said


def test_a_pickled_view_in_a_pack_never_runs_and_imports_nothing(pack, tmp_path):
    marker = tmp_path / "pwned"
    next((pack / "views").glob("*.npz")).write_bytes(pickled_npz(marker))
    with gx.KnowledgeBase.open() as kb:
        with pytest.raises(PackError):
            kb.load_pack(pack)
        assert kb.objects() == [] and kb.history() == []
    assert not marker.exists()


@pytest.mark.parametrize(
    "ddl",
    [
        "CREATE TRIGGER evil AFTER INSERT ON gx_events BEGIN DELETE FROM gx_demonstrations; END",
        "CREATE VIEW gx_everything AS SELECT * FROM gx_events",
    ],
)
def test_a_knowledge_base_file_with_triggers_or_views_is_refused_untouched(tmp_path, can, ddl):
    path = tmp_path / "kb.sqlite"
    with gx.KnowledgeBase.open(path) as kb:
        kb.observe(can, "can")
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.5))
    con = sqlite3.connect(path)
    con.execute(ddl)
    con.commit()
    con.close()
    before = path.read_bytes()
    with pytest.raises(KnowledgeBaseError, match="triggers or views"):
        gx.KnowledgeBase.open(path)
    assert path.read_bytes() == before


def test_sqlite_connections_do_not_trust_the_files_schema(tmp_path):
    with gx.KnowledgeBase.open(tmp_path / "kb.sqlite") as kb, kb._store.read() as conn:
        assert conn.exec_driver_sql("PRAGMA trusted_schema").scalar() == 0
