"""Write ``expected.json`` beside these manifests: what the demokit that wrote them (schema 1) reads from
each one: its reserved seeds (``training.dataset.manifest_seeds``) and its data card's facts
(``cards.context.card_context``). Run with that demokit first on the path:

    PYTHONPATH=/path/to/old/demokit python tests/data/manifests_v1/make_expected.py

The card facts later gained ``camera_stats`` (how camera exports store and normalize images), added to
``expected.json`` by hand as "" (these exports have no cameras).
"""

import json
from pathlib import Path

from demokit.cards.context import card_context
from demokit.manifest import Manifest
from demokit.training.dataset import manifest_seeds

HERE = Path(__file__).parent


def main() -> None:
    out = {}
    for p in sorted(HERE.glob("*.manifest.json")):
        m = Manifest.read(p)
        ctx = json.loads(json.dumps(card_context(m, name=p.stem), default=str))
        out[p.name] = {"kind": m.kind, "reserved_seeds": sorted(manifest_seeds(m)), "card": ctx}
    (HERE / "expected.json").write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
