"""Write ``expected.json`` beside these manifests: what the demokit that wrote them (schema 1) reads from
each one: its reserved seeds (``manifest_types.reserved_seeds``) and its data card's facts
(``cards.context.card_context``). Run with that demokit first on the path:

    PYTHONPATH=/path/to/old/demokit python tests/data/manifests_v1/make_expected.py

training, evaluation and expert manifests were written by demokit 6fe86c2 (schema 1, before the typed
classes) on a PushCube n25 export of studies/prepare_data.sh: `demokit train --dataset data --preset small
--steps 2 --seed 3`, `demokit eval --policy train-small --env PushCube-v1 --episodes 2 --max-episode-steps 4
--record eval-1`, `demokit expert train --env PushCube-v1 --timesteps 64 --n-envs 1 --n-steps 32
--batch-size 32 --eval-every 64 --eval-episodes 1 --final-eval-episodes 1 --max-episode-steps 16 --seed 5`.

The card facts later gained ``camera_stats`` (how camera exports store and normalize images), added to
``expected.json`` by hand as "" (these exports have no cameras); then ``h5_name`` ("trajectory.h5": none is a
raw file), ``stats.horizon_note`` (null: no median episode is shorter than the policy horizon) and ``hold``
("": no export holds frames).
"""

import json
from pathlib import Path

from demokit.cards.context import card_context
from demokit.manifest import Manifest
from demokit.manifest_types import reserved_seeds

HERE = Path(__file__).parent


def main() -> None:
    out = {}
    for p in sorted(HERE.glob("*.manifest.json")):
        m = Manifest.read(p)
        ctx = json.loads(json.dumps(card_context(m, name=p.stem), default=str))
        out[p.name] = {"kind": m.kind, "reserved_seeds": sorted(reserved_seeds(m)), "card": ctx}
    (HERE / "expected.json").write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
