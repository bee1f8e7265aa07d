"""The demonstrations dataclass and its .npz file: round trips, reproducibility, every bad-file case."""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest

import stlgan.data as data_module
import stlgan.data.npz as npz_module
from stlgan.data import Demonstrations, concatenate, load_demonstrations, save_demonstrations
from stlgan.errors import SchemaError


def make(rng: np.random.Generator, n: int = 4, steps: int = 6, **extra) -> Demonstrations:
    return Demonstrations.from_arrays(
        rng.normal(size=(n, steps, 2)),
        ("v_eg", "v_ot"),
        labels=[1 if i % 2 == 0 else -1 for i in range(n)],
        **extra,
    )


def full(rng: np.random.Generator, n: int = 4, steps: int = 6) -> Demonstrations:
    return make(
        rng,
        n,
        steps,
        states=rng.normal(size=(n, steps, 3)),
        state_names=("p", "v", "p_other"),
        actions=rng.normal(size=(n, steps - 1, 1)),
        env="driving",
        meta={"seed": 7, "episode": list(range(n)), "note": "ok"},
    )


def good_arrays(n: int = 3, steps: int = 5) -> dict[str, np.ndarray]:
    """The keys of a valid file, ready to be spoiled one at a time."""
    return {
        "features": np.zeros((n, steps, 2)),
        "feature_names": np.array(["x", "y"]),
        "labels": np.array([1, -1, 1][:n] + [1] * max(0, n - 3)),
        "states": np.zeros((n, steps, 1)),
        "state_names": np.array(["s"]),
        "actions": np.zeros((n, steps - 1, 2)),
        "env": np.array("navigation"),
        "meta": np.array('{"seed": 1}'),
    }


def write(tmp_path, **arrays) -> str:
    path = tmp_path / "demos.npz"
    np.savez(path, **arrays)
    return str(path)


# --------------------------------------------------------------------------------------------
# Round trips and reproducibility


def test_round_trip_keeps_everything(tmp_path, rng) -> None:
    demos = full(rng)
    path = tmp_path / "d.npz"
    save_demonstrations(path, demos)
    loaded = load_demonstrations(path)
    assert loaded == demos
    assert loaded.horizon == 5 and len(loaded) == 4
    assert loaded.features.dtype == np.float64 and loaded.labels.dtype == np.int64
    assert loaded.meta == {"seed": 7, "episode": [0, 1, 2, 3], "note": "ok"}


def test_minimal_file_and_float32_round_trip(tmp_path, rng) -> None:
    demos = Demonstrations.from_arrays(rng.normal(size=(2, 3, 1)).astype(np.float32), ["x"])
    save_demonstrations(tmp_path / "d.npz", demos)
    loaded = load_demonstrations(tmp_path / "d.npz")
    assert loaded.features.dtype == np.float32
    assert loaded.labels.tolist() == [1, 1]  # labels default to +1
    assert loaded.states is None and loaded.actions is None and loaded.env is None and loaded.meta == {}
    assert loaded == demos


def test_saving_is_byte_for_byte_reproducible(tmp_path, rng) -> None:
    demos = full(rng)
    save_demonstrations(tmp_path / "a.npz", demos)
    save_demonstrations(tmp_path / "b.npz", load_demonstrations(tmp_path / "a.npz"))
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    # ... and the archive holds plain arrays only
    with np.load(tmp_path / "a.npz", allow_pickle=False) as archive:
        assert sorted(archive.files) == sorted(data_module.KEYS)


def test_an_interrupted_save_leaves_the_old_file_intact(tmp_path, rng, monkeypatch) -> None:
    path = tmp_path / "d.npz"
    save_demonstrations(path, make(rng))
    before = path.read_bytes()

    def explode(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(np.lib.format, "write_array", explode)
    with pytest.raises(KeyboardInterrupt):
        save_demonstrations(path, full(rng))
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["d.npz"]  # no temporary file left behind


def test_empty_demonstrations_cannot_be_saved(tmp_path, rng) -> None:
    with pytest.raises(SchemaError, match="empty"):
        save_demonstrations(tmp_path / "d.npz", make(rng).subset([]))
    assert not (tmp_path / "d.npz").exists()


# --------------------------------------------------------------------------------------------
# Views and helpers


def test_positives_negatives_and_subset(rng) -> None:
    demos = full(rng, n=5)
    positives, negatives = demos.positives(), demos.negatives()
    assert positives.labels.tolist() == [1, 1, 1] and negatives.labels.tolist() == [-1, -1]
    np.testing.assert_array_equal(negatives.features, demos.features[[1, 3]])
    np.testing.assert_array_equal(negatives.actions, demos.actions[[1, 3]])
    assert negatives.meta["episode"] == [1, 3] and negatives.meta["seed"] == 7  # per-trace lists follow
    picked = demos.subset([4, 0])
    np.testing.assert_array_equal(picked.states, demos.states[[4, 0]])
    assert picked.meta["episode"] == [4, 0]
    none = demos.positives().negatives()
    assert len(none) == 0 and none.horizon == demos.horizon
    with pytest.raises(SchemaError, match="out of range"):
        demos.subset([5])
    with pytest.raises(SchemaError, match="boolean mask"):
        demos.subset(np.array([True, False]))


def test_concatenate(rng) -> None:
    a, b = full(rng, n=2), full(rng, n=3)
    both = concatenate([a, b])
    assert len(both) == 5 and both.env == "driving"
    np.testing.assert_array_equal(both.features, np.concatenate([a.features, b.features]))
    np.testing.assert_array_equal(both.actions, np.concatenate([a.actions, b.actions]))
    assert both.meta["episode"] == [0, 1, 0, 1, 2]
    with pytest.raises(SchemaError, match="horizon T"):
        concatenate([a, full(rng, n=2, steps=7)])
    with pytest.raises(SchemaError, match="actions present"):
        concatenate([a, make(rng, n=2, states=a.states, state_names=a.state_names, env="driving")])
    with pytest.raises(SchemaError, match="different systems"):
        concatenate([a, make(rng, n=2, env="navigation", states=a.states, state_names=a.state_names)])
    with pytest.raises(SchemaError, match="at least one"):
        concatenate([])


def test_construction_checks_quote_the_shapes(rng) -> None:
    with pytest.raises(SchemaError, match=r"'labels' has shape \[3\], expected \[N\] = \[4\]"):
        Demonstrations.from_arrays(np.zeros((4, 3, 1)), ["x"], [1, 1, 1])
    with pytest.raises(
        SchemaError, match=r"'actions' has shape \[4, 3, 1\], expected \[N, T, m\] = \[4, 2, m\]"
    ):
        Demonstrations.from_arrays(np.zeros((4, 3, 1)), ["x"], actions=np.zeros((4, 3, 1)))
    with pytest.raises(SchemaError, match="without 'state_names'"):
        Demonstrations.from_arrays(np.zeros((4, 3, 1)), ["x"], states=np.zeros((4, 3, 1)))
    with pytest.raises(SchemaError, match="which is not JSON"):
        make(rng, meta={"seed": np.int64(3)})
    with pytest.raises(SchemaError, match="a non-empty string of letters"):
        make(rng, env="")


# --------------------------------------------------------------------------------------------
# Every bad file: one clear message naming the file and the key


def spoiled(key: str, value) -> dict[str, np.ndarray]:
    arrays = good_arrays()
    if value is None:
        del arrays[key]
    else:
        arrays[key] = value
    return arrays


def nan_at(shape, index, value=np.nan) -> np.ndarray:
    array = np.zeros(shape)
    array[index] = value
    return array


BAD_FILES = [
    ("missing labels", spoiled("labels", None), r"missing key 'labels' \(the file has: actions, env"),
    ("missing features", spoiled("features", None), "missing key 'features'"),
    ("unknown key", {**good_arrays(), "lables": np.ones(3)}, "unknown key 'lables'"),
    ("features rank 2", spoiled("features", np.zeros((3, 5))), r"'features' has shape \[3, 5\] \(rank 2\)"),
    ("features not float", spoiled("features", np.full((3, 5, 2), "a")), "'features' must be a float array"),
    (
        "labels too short",
        spoiled("labels", np.array([1, -1])),
        r"'labels' has shape \[2\], expected \[N\] = \[3\]",
    ),
    ("labels outside", spoiled("labels", np.array([1, 0, -1])), "must be \\+1 or -1, got 0 at trajectory 1"),
    ("labels 2", spoiled("labels", np.array([1, 2, -1])), "got 2 at trajectory 1"),
    ("names count", spoiled("feature_names", np.array(["x"])), r"'feature_names' has 1 names \['x'\]"),
    ("duplicate names", spoiled("feature_names", np.array(["x", "x"])), "duplicate names: x"),
    (
        "names not text",
        spoiled("feature_names", np.array([1, 2])),
        "'feature_names' must be a 1-D array of strings",
    ),
    ("states length", spoiled("states", np.zeros((3, 4, 1))), r"'states' has shape \[3, 4, 1\], expected"),
    ("state names alone", spoiled("states", None), "'state_names' is given without 'states'"),
    ("actions length", spoiled("actions", np.zeros((3, 5, 2))), r"'actions' has shape \[3, 5, 2\]"),
    (
        "nan features",
        spoiled("features", nan_at((3, 5, 2), (2, 4, 1))),
        r"'features' is nan at trace 2, time step 4",
    ),
    (
        "inf states",
        spoiled("states", nan_at((3, 5, 1), (1, 0, 0), np.inf)),
        r"'states' is inf at trace 1, time step 0",
    ),
    (
        "nan actions",
        spoiled("actions", nan_at((3, 4, 2), (0, 3, 1))),
        r"'actions' is nan at trace 0, time step 3",
    ),
    ("meta not json", spoiled("meta", np.array("{seed: 1")), "'meta' is not valid JSON"),
    ("meta not object", spoiled("meta", np.array("[1, 2]")), "'meta' must be a JSON object, got a JSON list"),
    ("env not text", spoiled("env", np.array(3)), "'env' must be a single string"),
    ("no steps", {**good_arrays(), "features": np.zeros((3, 0, 2))}, "no time steps"),
    (
        "empty",
        {"features": np.zeros((0, 5, 2)), "feature_names": np.array(["x", "y"]), "labels": np.zeros(0, int)},
        "holds no trajectories",
    ),
]


@pytest.mark.parametrize(("case", "arrays", "message"), BAD_FILES, ids=[case for case, _, _ in BAD_FILES])
def test_bad_file_gives_one_clear_message(tmp_path, case, arrays, message) -> None:
    path = write(tmp_path, **arrays)
    with pytest.raises(SchemaError, match=message) as info:
        load_demonstrations(path)
    assert str(info.value).startswith(f"{path}: ")
    assert "\n" not in str(info.value)


def test_files_that_are_not_npz(tmp_path) -> None:
    missing = tmp_path / "nowhere.npz"
    with pytest.raises(SchemaError, match="no such file"):
        load_demonstrations(missing)
    text = tmp_path / "text.npz"
    text.write_text("features,labels\n1,2\n")
    with pytest.raises(
        SchemaError, match=r"text.npz: not a .npz archive \(it starts with text: 'features,labels'\)$"
    ):
        load_demonstrations(text)
    single = tmp_path / "single.npy"
    np.save(single, np.zeros((2, 3, 1)))
    with pytest.raises(SchemaError, match="single .npy array"):
        load_demonstrations(single)
    with pytest.raises(SchemaError, match="is a folder"):
        load_demonstrations(tmp_path)
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(SchemaError, match=r"not a .npz archive \(the file is empty\)"):
        load_demonstrations(empty)
    binary = tmp_path / "image.npz"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00")
    with pytest.raises(SchemaError, match=r"starts with the bytes 89 50 4e 47 0d 0a 1a 0a"):
        load_demonstrations(binary)


def test_a_device_is_named_and_never_read_to_the_end() -> None:
    with pytest.raises(SchemaError, match=r"^/dev/zero: not a regular file"):
        load_demonstrations("/dev/zero")


def test_truncated_archive(tmp_path, rng) -> None:
    path = tmp_path / "d.npz"
    save_demonstrations(path, full(rng))
    path.write_bytes(path.read_bytes()[:300])
    with pytest.raises(SchemaError, match=f"^{path}: "):
        load_demonstrations(path)


class Hostile:
    """Unpickling this would run code; the loader must never get that far."""

    def __reduce__(self):
        return (os.system, ("echo pwned > /dev/null",))


def test_pickled_content_is_refused(tmp_path) -> None:
    arrays = good_arrays()
    arrays["meta"] = np.array([Hostile()], dtype=object)
    path = write(tmp_path, **arrays)
    with pytest.raises(SchemaError, match="key 'meta' cannot be read"):
        load_demonstrations(path)
    raw_pickle = tmp_path / "pickle.npz"
    raw_pickle.write_bytes(pickle.dumps({"features": np.zeros((1, 2, 1))}))
    with pytest.raises(SchemaError, match="a Python pickle, which stlgan never loads"):
        load_demonstrations(raw_pickle)


# --------------------------------------------------------------------------------------------
# Hostile files: each gives one SchemaError naming the key (issue 18, item 5 and 12)


@pytest.mark.parametrize(
    ("meta", "message"),
    [
        ("[" * 10_000 + "]" * 10_000, "'meta' nests more than 32 levels deep"),  # json's own recursion
        ('{"a": ' + "[" * 40 + "]" * 40 + "}", r"'meta' nests more than 32 levels deep \(at meta.a"),
        ('{"seed": ' + "9" * 5000 + "}", "'meta' holds a number stlgan cannot read"),  # > 4300 digits
        (
            '{"seed": ' + "9" * 30 + "}",
            "meta.seed is an integer of 100 bits; meta integers must fit in 64 bits",
        ),
        ('{"x": NaN}', "meta.x is nan; meta numbers must be finite"),
        ('{"x": "\\ud800"}', r"meta.x holds an invalid character '\\ud800'"),
    ],
)
def test_hostile_meta_is_refused_by_name(tmp_path, meta, message) -> None:
    arrays = good_arrays()
    arrays["meta"] = np.array(meta)
    path = write(tmp_path, **arrays)
    with pytest.raises(SchemaError, match=message) as info:
        load_demonstrations(path)
    assert str(info.value).startswith(f"{path}: ") and len(str(info.value)) < 300


def test_meta_built_in_code_is_held_to_the_same_limits(rng) -> None:
    deep: list = []
    for _ in range(100):
        deep = [deep]
    with pytest.raises(SchemaError, match="nests more than 32 levels"):
        make(rng, meta={"deep": deep})
    with pytest.raises(SchemaError, match="meta.big is an integer of 70 bits"):
        make(rng, meta={"big": 2**69})
    assert make(rng, meta={"ok": [[1, 2.5, None, True, "t"]], "big": 2**63 - 1}).meta["big"] == 2**63 - 1


def test_feature_names_that_are_not_utf8_are_refused(tmp_path) -> None:
    arrays = good_arrays()
    arrays["feature_names"] = np.array([b"x", b"\xff\xfe"])
    path = write(tmp_path, **arrays)
    with pytest.raises(SchemaError, match=r"'feature_names'\[1\] is stored as bytes that are not UTF-8 text"):
        load_demonstrations(path)
    arrays["feature_names"] = np.array([b"x", b"y"])  # plain ASCII bytes are fine
    assert load_demonstrations(write(tmp_path, **arrays)).feature_names == ("x", "y")


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("and", "'and' is a keyword of the formula language"),
        ("G", "'G' is a keyword"),
        ("true", "'true' is a keyword"),
        ("у", r"'у' is not a name a formula can use \(names match \[A-Za-z_\]"),  # Cyrillic u
        ("p-x", "'p-x' is not a name a formula can use"),
        ("2x", "'2x' is not a name"),
        ("\x1b[31m", r"'\\x1b\[31m' is not a name"),  # a terminal escape is shown escaped
    ],
)
def test_feature_names_a_formula_cannot_read_back_are_refused(tmp_path, name, message) -> None:
    arrays = good_arrays()
    arrays["feature_names"] = np.array(["x", name])
    path = write(tmp_path, **arrays)
    with pytest.raises(SchemaError, match=r"'feature_names'\[1\]: " + message):
        load_demonstrations(path)
    with pytest.raises(SchemaError, match="no formula could read that column"):
        Demonstrations.from_arrays(np.zeros((1, 2, 2)), ["x", name])


def test_names_the_grammar_allows_are_accepted() -> None:
    names = ("x", "_private", "Gx", "and_then", "v_eg2", "U1")
    assert Demonstrations.from_arrays(np.zeros((1, 2, len(names))), names).feature_names == names


def test_a_huge_text_member_is_refused_before_it_is_read(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(npz_module, "MAX_TEXT_MEMBER_BYTES", 1000)  # read where the loader reads it
    arrays = good_arrays()
    arrays["meta"] = np.array('{"note": "' + "x" * 2000 + '"}')
    path = write(tmp_path, **arrays)
    with pytest.raises(SchemaError, match=r"key 'meta' is [\d,]+ bytes; text keys hold at most 1,000"):
        load_demonstrations(path)


def test_a_lying_array_header_is_refused_without_allocating(tmp_path) -> None:
    path = tmp_path / "lying.npz"
    save_demonstrations(path, Demonstrations.from_arrays(np.zeros((2, 3, 1)), ["x"]))
    honest = b"'shape': (2, 3, 1), }"
    lying = b"'shape': (99999999, 99999, 9), }"  # about 720 TB of float64, in a 48-byte member
    raw = path.read_bytes()
    start = raw.index(honest)
    padding = raw.index(b"\n", start) - start - len(honest)  # the header's spaces absorb the longer text
    assert padding > len(lying) - len(honest)
    spoiled = (
        raw[:start]
        + lying
        + b" " * (padding - len(lying) + len(honest))
        + raw[start + len(honest) + padding :]
    )
    path.write_bytes(spoiled)
    with pytest.raises(SchemaError, match=f"^{path}: key 'features' cannot be read"):
        load_demonstrations(path)
