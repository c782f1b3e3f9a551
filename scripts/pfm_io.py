"""PFM reading for the Python scripts (depth and confidence maps that amvs writes)."""
import numpy as np


def read_pfm(path):
    """The image of a PFM file, top row first: (height, width) for 'Pf', (height, width, 3) for
    'PF', float32. Raises OSError when the file cannot be read and ValueError when it is not a
    complete PFM."""
    with open(path, "rb") as f:
        kind = f.readline().strip()
        if kind not in (b"Pf", b"PF"):
            raise ValueError(f"{path}: not a PFM file (first line {kind[:16]!r})")
        try:
            width, height = (int(v) for v in f.readline().split())
            scale = float(f.readline())
        except ValueError:
            raise ValueError(f"{path}: malformed PFM header") from None
        channels = 3 if kind == b"PF" else 1
        count = width * height * channels
        data = np.frombuffer(f.read(count * 4), dtype="<f4" if scale < 0 else ">f4")
    if data.size != count:
        raise ValueError(f"{path}: truncated ({data.size} of {count} values)")
    image = data.reshape(height, width, channels)[::-1].astype(np.float32)
    return image[..., 0] if channels == 1 else image
