"""mocap_id.io.atomic: a file or a whole results folder is replaced only once it is complete."""

import pytest

from mocap_id.io.atomic import atomic_folder, atomic_write_text


class Boom(RuntimeError):
    pass


def test_atomic_folder_replaces_only_when_complete(tmp_path):
    out = tmp_path / "deep" / "results"  # the parent is created
    with atomic_folder(out) as tmp:
        (tmp / "a.txt").write_text("one")
        assert not out.exists()  # nothing under the final name while writing
    assert (out / "a.txt").read_text() == "one"
    with pytest.raises(Boom):
        with atomic_folder(out) as tmp:
            (tmp / "a.txt").write_text("half")
            raise Boom
    assert (out / "a.txt").read_text() == "one"  # the earlier result is intact
    with atomic_folder(out) as tmp:
        (tmp / "b.txt").write_text("two")
    assert sorted(p.name for p in out.iterdir()) == ["b.txt"]  # replaced whole, not merged
    assert sorted(p.name for p in out.parent.iterdir()) == ["results"]  # no temporary folder left


def test_atomic_write_text_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    p = atomic_write_text(tmp_path / "f.txt", "old")
    import mocap_id.io.atomic as A

    def fail(*a, **k):
        raise Boom

    monkeypatch.setattr(A.os, "replace", fail)
    with pytest.raises(Boom):
        atomic_write_text(p, "new")
    assert p.read_text() == "old" and sorted(x.name for x in tmp_path.iterdir()) == ["f.txt"]


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_written_files_and_folders_get_the_umask_permissions(tmp_path, umask):
    """tempfile makes its files 0600 and folders 0700; what is written must get the mode a plainly created file
    or folder would (0666 / 0777 less the umask), or a lab's shared results folder turns private."""
    import os
    import stat

    from mocap_id.io.atomic import atomic_write
    from mocap_id.io.manifest import write_json_atomic

    old = os.umask(umask)
    try:
        f = atomic_write_text(tmp_path / "f.txt", "x")
        g = atomic_write(tmp_path / "g.bin", lambda t: open(t, "wb").close(), "file", fsync=False)
        j = write_json_atomic(tmp_path / "j.json", {"a": 1}, fsync=False)
        with atomic_folder(tmp_path / "results") as tmp:
            (tmp / "inside.txt").write_text("y")
        plain = tmp_path / "plain.txt"
        plain.write_text("z")
    finally:
        os.umask(old)

    def mode(p):
        return stat.S_IMODE(os.stat(p).st_mode)

    assert mode(f) == mode(g) == mode(j) == mode(plain) == 0o666 & ~umask
    assert mode(tmp_path / "results") == 0o777 & ~umask


def test_a_file_system_that_refuses_chmod_still_gets_the_result(tmp_path, monkeypatch):
    import os

    def refuse(*a, **k):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "chmod", refuse)
    p = atomic_write_text(tmp_path / "f.txt", "kept")
    with atomic_folder(tmp_path / "results") as tmp:
        (tmp / "a.txt").write_text("one")
    assert p.read_text() == "kept" and (tmp_path / "results" / "a.txt").read_text() == "one"
