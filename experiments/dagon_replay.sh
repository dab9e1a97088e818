#!/usr/bin/env bash
# The six real Dagon runs streamed through gates trained on simulated contexts of the identified
# Dagon model (conf/vehicle/dagon.yaml, the nominal context 0 of the D10 table). The runs are
# ordinary operation of the vehicle, so a gate that carries over from simulation to the real
# vehicle says context 0. Run from the project root; about 1.5 min on a 2-core CPU with the D10
# dataset cached (26 s with the monitor's light LSTM gate cached too, session 56). Writes
# experiments/results/dagon_replay/.
set -euo pipefail
out=experiments/results/dagon_replay
log=../shared/data/dagon/dagon_runs.csv

# 1. D10 residual gates, trained clean and with the noise condition's sensor noise
#    (data.noise_condition_std); the gates are inputs here, kept outside the results
python -m auvjax.run experiment=ten_classes model=residual noise=both hydra.run.dir=outputs/dagon_replay_gates
# 2. the runs (logged every 0.25 s: replayed resampled to the gates' 1 Hz) through the clean-trained gate
python -m auvjax.monitor gate=outputs/dagon_replay_gates/clean/gates/residual log=$log compare_residual=false \
    hydra.run.dir=$out/residual_clean
# 3. through gates trained with sensor noise: the monitor's light LSTM on the dataset's windows
#    (its quick recipe) and the residual gate
python -m auvjax.monitor log=$log gate_training=windows noise=true hydra.run.dir=$out/noise
# 4. the clean-trained residual gate with its experts' residual std floored at the simulated nominal
#    vehicle's own one-step error on the fitted runs (the mean acceleration NRMSE of conf/vehicle/dagon.yaml
#    on runs 1-5, experiments/results/sysid_dagon_symmetric/report.json: 0.43)
python -m auvjax.monitor log=$log 'gate_training=[]' residual.sigma_floor=0.43 hydra.run.dir=$out/residual_floor

python - "$out" <<'PY'
import json, sys
from pathlib import Path

out = Path(sys.argv[1])
lines = ["| gates trained | gate | run 1 | run 2 | run 3 | run 4 | run 5 | run 6 (unseen by the fit) | all runs | "
         "declared changes |", "|---|---|---|---|---|---|---|---|---|---|"]
for name, label in (("residual_clean", "clean"), ("noise", "with sensor noise"),
                    ("residual_floor", "clean, std floor 0.43")):
    rep = json.loads((out / name / "log_replay.json").read_text())
    for gate in rep["runs"][next(iter(rep["runs"]))]:
        share = [rep["runs"][r][gate]["context_share"] for r in rep["runs"]]
        total = [sum(col) for col in zip(*share)]
        changes = sum(len(rep["runs"][r][gate]["declared_changes"]) for r in rep["runs"])
        cells = [f"{s[0] / sum(s):.2f}" for s in share] + [f"**{total[0] / sum(total):.2f}**", str(changes)]
        lines.append(f"| {label} | {gate} | " + " | ".join(cells) + " |")
text = ("Share of each run's samples (1 Hz) whose most likely context is 0, the nominal vehicle\n"
        "(experiments/dagon_replay.sh):\n\n" + "\n".join(lines) + "\n")
(out / "summary.md").write_text(text)
print(text)
PY
