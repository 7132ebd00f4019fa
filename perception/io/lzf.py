"""LZF decompression (the codec of PCD ``DATA binary_compressed``), in plain Python."""

from __future__ import annotations

__all__ = ["lzf_decompress"]


def lzf_decompress(data: bytes, expected_size: int) -> bytes:
    """Decompress an LZF stream to exactly ``expected_size`` bytes.

    Raises:
        ValueError: the stream is corrupt or does not decode to ``expected_size`` bytes.

    """
    out = bytearray(expected_size)
    ip = op = 0
    n = len(data)
    while ip < n:
        ctrl = data[ip]
        ip += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            length = ctrl + 1
            if ip + length > n or op + length > expected_size:
                raise ValueError("literal run past the end of the stream")
            out[op:op + length] = data[ip:ip + length]
            ip += length
            op += length
        else:  # back reference
            length = ctrl >> 5
            if length == 7:
                if ip >= n:
                    raise ValueError("truncated back reference")
                length += data[ip]
                ip += 1
            if ip >= n:
                raise ValueError("truncated back reference")
            ref = op - ((ctrl & 0x1F) << 8) - data[ip] - 1
            ip += 1
            length += 2
            if ref < 0 or op + length > expected_size:
                raise ValueError("back reference outside the output")
            if ref + length <= op:
                out[op:op + length] = out[ref:ref + length]
            else:  # overlapping copy repeats the pattern
                for i in range(length):
                    out[op + i] = out[ref + i]
            op += length
    if op != expected_size:
        raise ValueError(f"decoded {op} bytes, expected {expected_size}")
    return bytes(out)
