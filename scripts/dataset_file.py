"""Reading and writing our `*.msgpack.zst` dataset files (zstd over msgpack, numpy arrays in
msgpack-numpy encoding) for the analysis scripts beside this one: a list of frames, each a map
of fields (`pos`, `vel`, `box`, `box_normals`, `grav`, …)."""
import msgpack
import numpy as np
import zstandard


def _kind(a):
    return a[b"type"] if isinstance(a[b"type"], str) else a[b"type"].decode()


def array(a):
    """An encoded array record → numpy array (a view of its bytes)."""
    return np.frombuffer(a[b"data"], dtype=np.dtype(_kind(a))).reshape(a[b"shape"])


def put(a, x):
    """Replace an encoded array record's contents with `x`, keeping its dtype."""
    x = np.ascontiguousarray(x, dtype=np.dtype(_kind(a)))
    a[b"data"], a[b"shape"] = x.tobytes(), list(x.shape)


def frames(path):
    raw = zstandard.ZstdDecompressor().decompressobj().decompress(open(path, "rb").read())
    return msgpack.unpackb(raw, raw=False, strict_map_key=False)


def save(path, frame_list):
    open(path, "wb").write(zstandard.ZstdCompressor().compress(msgpack.packb(frame_list, use_bin_type=True)))
