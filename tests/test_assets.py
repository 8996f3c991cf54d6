"""The repository's user-facing ``assets/`` are byte-identical to the copies the crates compile
in, and ``bimanual.assets`` serves exactly those files.

Each crate compiles in files from its own package only (so it builds from ``cargo package``
alone); ``assets/`` at the root is the copy users, docs and ``bimanual.assets`` refer to.
Regenerate both copies with ``cargo run -p bimanual-humanoid --example write_humanoid_urdf``
(URDF) and ``python scripts/write_foxglove_layout.py`` (layout); copy edited scenarios both ways
by hand.
"""

from pathlib import Path

import pytest

import bimanual

ROOT = Path(__file__).resolve().parent.parent
ASSETS = ROOT / "assets"

# Root asset (path under assets/) -> the crate copy that is compiled in.
CRATE_COPIES = {
    "robots/humanoid.urdf": "crates/bimanual-humanoid/data/humanoid.urdf",
    "foxglove/bimanual-layout.json": "crates/bimanual-py/assets/bimanual-layout.json",
    "foxglove/bimanual-layout-kinematic.json": "crates/bimanual-py/assets/bimanual-layout-kinematic.json",
    **{
        f"scenarios/{p.name}": f"crates/bimanual-sim/scenarios/{p.name}"
        for p in sorted((ROOT / "crates/bimanual-sim/scenarios").glob("*.toml"))
    },
}

pytestmark = pytest.mark.skipif(not ASSETS.is_dir(), reason="needs the repository checkout")


def test_every_root_asset_has_a_crate_copy_and_back():
    root_files = {p.relative_to(ASSETS).as_posix() for p in ASSETS.rglob("*") if p.is_file()}
    assert root_files == set(CRATE_COPIES)


@pytest.mark.parametrize("name", sorted(CRATE_COPIES))
def test_root_asset_is_byte_identical_to_the_crate_copy(name):
    root = (ASSETS / name).read_bytes()
    compiled = (ROOT / CRATE_COPIES[name]).read_bytes()
    assert root == compiled, f"assets/{name} and {CRATE_COPIES[name]} differ"


def test_bundled_assets_are_the_root_files():
    assert sorted(bimanual.assets.names()) == sorted(CRATE_COPIES)
    for name in CRATE_COPIES:
        assert bimanual.assets.text(name).encode() == (ASSETS / name).read_bytes(), name
