#!/usr/bin/env bash
# The short prepared check of the CUDA path (issue 12, item 4), for a machine with a GPU.
#
# Runs, each with its output under OUT (default ./out/cuda-check):
#   1. the CPU-vs-CUDA equality tests and the device tests (pytest -k "cuda or device": they skip without CUDA);
#   2. `datagen build-masks --device cuda` on the demo sequence with configs/classical.yaml, and with the
#      Mask R-CNN and VGG-16 backends (random weights), each timed;
#   3. benchmarks/cost_volume.py --device cuda (the network's cost volume against the official algorithm);
#   4. ShardLoader batches moved to the GPU and converted there by to_network (bit-equal to the float path);
#   5. benchmarks/train_step.py in one process and as one DDP rank on nccl (issue 22), and, with 2 or more
#      GPUs, a `monorec train --nproc 2` smoke run (nccl: device-tensor reductions, rank 0 writes).
#
#     bash benchmarks/cuda_check.sh [OUT]          # DEVICE=cpu bash ... runs the same steps on the CPU
#
# It needs torch with CUDA, the project installed (pip install -e '.[test]') or on PYTHONPATH, and takes a
# few minutes on one GPU. Every step runs even when one fails; the exit status is that of the first failure.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/cuda-check}
DEVICE=${DEVICE:-cuda}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
status=0
step() {  # step NAME COMMAND...: run, log to OUT/NAME.log, keep the first failure
    local name=$1
    shift
    echo "== $name: $*"
    local start=$SECONDS
    "$@" >"$OUT/$name.log" 2>&1
    local rc=$?
    echo "   exit $rc in $((SECONDS - start)) s (log: $OUT/$name.log)"
    tail -n 5 "$OUT/$name.log"
    if [ $rc -ne 0 ] && [ $status -eq 0 ]; then status=$rc; fi
}

python -c "import torch; print('torch', torch.__version__, 'cuda', torch.cuda.is_available(), \
torch.cuda.get_device_name(0) if torch.cuda.is_available() else '')"
step equality python -m pytest -q -p no:cacheprovider -k "cuda or device"
step synth datagen synth --out "$OUT/dataset" --frames 12 --seed 3
for backends in classical maskrcnn+vgg16; do
    sets=()
    if [ "$backends" = maskrcnn+vgg16 ]; then
        sets=(--set instances.backend=maskrcnn --set instances.maskrcnn.random_weights=true
            --set perceptual.backend=vgg16 --set perceptual.vgg16.random_weights=true)
    fi
    step "build-masks-$backends" datagen build-masks --config configs/classical.yaml --dataset "$OUT/dataset" \
        --sequences 00 --out "$OUT/masks-$backends" --device "$DEVICE" --workers 0 "${sets[@]}"
done
step cost-volume python benchmarks/cost_volume.py --device "$DEVICE" --repeats 3 --batches 1 2
step shard-loader python - "$OUT" "$DEVICE" <<'EOF'
import sys
from pathlib import Path

import torch

from datagen.config import load_pipeline_config
from datagen.shards import build_shards
from monorec.data import ShardDataset, to_network
from monorec.shard_loader import ShardLoader

out, device = Path(sys.argv[1]), sys.argv[2]
cfg = load_pipeline_config(None, [])
build_shards(out / "dataset", ["00"], cfg, out / "shards", out / "masks-classical")
for jitter in (False, True):
    make = lambda images: ShardLoader(  # noqa: E731
        ShardDataset(out / "shards", images=images, color_augmentation=jitter, target="gt"),
        batch_size=4, num_workers=2, generator=torch.Generator().manual_seed(1),
    )
    for (f, _), (u, _) in zip(make("float"), make("uint8")):
        on_gpu = to_network({k: v.to(device) if torch.is_tensor(v) else [x.to(device) for x in v]
                             for k, v in u.items()})
        assert torch.equal(on_gpu["keyframe"].cpu(), f["keyframe"]), "to_network on the device differs"
        assert all(torch.equal(a.cpu(), b) for a, b in zip(on_gpu["frames"], f["frames"]))
    print(f"jitter {jitter}: uint8 batches converted on {device} equal the float batches")
EOF
step train-step python benchmarks/train_step.py --device "$DEVICE" --size 256x512 --batch 4 --steps 3
if [ "$DEVICE" = cuda ]; then
    step train-step-ddp python benchmarks/train_step.py --device cuda --size 256x512 --batch 4 --steps 3 --nproc 1 --ddp
fi
gpus=$(python -c "import torch; print(torch.cuda.device_count())")
if [ "$DEVICE" = cuda ] && [ "$gpus" -ge 2 ]; then
    step train-nccl python -m monorec.cli train --config configs/train/depth_bootstrap.yaml --shards "$OUT/shards" \
        --val-shards "$OUT/shards" --out "$OUT/train-nccl" --nproc 2 --set data.batch_size=4 \
        --set trainer.max_steps=4 --set trainer.steps_per_epoch=2 --set trainer.monitor=loss --set data.target=gt
else
    echo "== train-nccl: skipped (needs 2 GPUs; this machine has $gpus)"
fi
exit $status
