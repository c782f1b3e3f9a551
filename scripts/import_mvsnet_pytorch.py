#!/usr/bin/env python3
"""Convert an MVSNet_pytorch checkpoint (.ckpt from its train.py) into an adaptive_mvs checkpoint.

Usage:
  /usr/bin/python3 scripts/import_mvsnet_pytorch.py model_000014.ckpt models/mvsnet_dtu.pt \
      [--amvs build/amvs] [--num-depths 192] [-- extra amvs import-weights options]

The .ckpt holds {'epoch', 'model': state_dict, 'optimizer': ...}; names may carry a 'module.'
prefix (DataParallel) and may include the refinement branch, which this network does not use.
The state dict is re-saved in PyTorch's zip format (readable from C++) and handed to
`amvs import-weights`, which checks every name and shape against the network.
Needs Debian's python3-torch.
"""
import argparse
import os
import subprocess
import sys
import tempfile


def find_amvs(explicit):
    if explicit:
        return explicit
    here = os.path.dirname(os.path.abspath(__file__))
    # Installed, this script sits beside amvs (lib/adaptive_mvs); in the source tree, build/.
    for candidate in (os.path.join(here, 'amvs'), os.path.join(here, '..', 'build', 'amvs'),
                      os.path.join(here, '..', 'build-core', 'amvs')):
        if os.path.isfile(candidate):
            return os.path.abspath(candidate)
    return 'amvs'


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('checkpoint', help='MVSNet_pytorch .ckpt (or a bare state dict)')
    parser.add_argument('output', help='adaptive_mvs checkpoint to write (.pt)')
    parser.add_argument('--amvs', help='path of the amvs program (default: build/amvs)')
    parser.add_argument('--num-depths', type=int, default=192)
    parser.add_argument('extra', nargs='*', help='more options for amvs import-weights')
    args = parser.parse_args()

    try:
        import torch
    except ImportError:
        sys.exit('import_mvsnet_pytorch.py: needs PyTorch; on Debian: apt-get install python3-torch')

    try:
        ckpt = torch.load(args.checkpoint, map_location='cpu')
    except Exception as e:  # noqa: BLE001 - report any unreadable file the same way
        sys.exit(f'{args.checkpoint}: cannot read as a PyTorch checkpoint: {e}')
    state = ckpt.get('model', ckpt) if isinstance(ckpt, dict) else None
    if not isinstance(state, dict) or not all(torch.is_tensor(v) for v in state.values()):
        sys.exit(f'{args.checkpoint}: expected a dict with a "model" state dict of tensors')
    state = {(k[len('module.'):] if k.startswith('module.') else k): v.detach().cpu()
             for k, v in state.items()}

    with tempfile.TemporaryDirectory() as tmp:
        plain = os.path.join(tmp, 'state_dict.pt')
        torch.save(state, plain, _use_new_zipfile_serialization=True)
        cmd = [find_amvs(args.amvs), 'import-weights', plain, args.output,
               '--num-depths', str(args.num_depths)] + args.extra
        result = subprocess.run(cmd)
        if result.returncode != 0:
            sys.exit(result.returncode)


if __name__ == '__main__':
    main()
