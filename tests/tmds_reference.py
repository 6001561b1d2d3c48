"""A TMDS encoder written from DVI 1.0's flow chart, the reference the encoder's and the
decoder's tests both measure against.
"""

__all__ = ["TOKENS", "reference_encode", "shortest_paths", "reachable_codes"]

# DVI 1.0's control token for (c1, c0), written as the specification writes them, q_out[9]
# first.
TOKENS = {(0, 0): 0b1101010100, (0, 1): 0b0010101011,
          (1, 0): 0b0101010100, (1, 1): 0b1010101011}


def ones(bits):
    return sum(bits)


def reference_encode(byte, cnt):
    """DVI 1.0's TMDS encoding flow chart for one data byte, step by step on bit lists.

    Returns the symbol (q_out[0] in bit 0) and the new running disparity ``Cnt(t)``.
    """
    d = [(byte >> i) & 1 for i in range(8)]
    q_m = [d[0]]
    if ones(d) > 4 or (ones(d) == 4 and d[0] == 0):
        for i in range(1, 8):
            q_m.append(1 - (q_m[i - 1] ^ d[i]))
        q_m.append(0)
    else:
        for i in range(1, 8):
            q_m.append(q_m[i - 1] ^ d[i])
        q_m.append(1)
    n1, n0 = ones(q_m[:8]), 8 - ones(q_m[:8])
    if cnt == 0 or n1 == n0:
        q_out = [b if q_m[8] else 1 - b for b in q_m[:8]] + [q_m[8], 1 - q_m[8]]
        cnt += (n1 - n0) if q_m[8] else (n0 - n1)
    elif (cnt > 0 and n1 > n0) or (cnt < 0 and n0 > n1):
        q_out = [1 - b for b in q_m[:8]] + [q_m[8], 1]
        cnt += 2 * q_m[8] + (n0 - n1)
    else:
        q_out = q_m[:8] + [q_m[8], 0]
        cnt += -2 * (1 - q_m[8]) + (n1 - n0)
    return sum(b << i for i, b in enumerate(q_out)), cnt


def shortest_paths(cnt):
    """Every running disparity the flow chart reaches from ``cnt``, breadth first, with for
    each the shortest byte sequence that reaches it.
    """
    paths, frontier = {cnt: []}, [cnt]
    while frontier:
        nxt = []
        for cnt in frontier:
            for byte in range(256):
                _, new = reference_encode(byte, cnt)
                if new not in paths:
                    paths[new] = paths[cnt] + [byte]
                    nxt.append(new)
        frontier = nxt
    return paths


def reachable_codes():
    """Every data symbol the flow chart sends, for every byte from every running disparity
    it reaches from zero.
    """
    return {reference_encode(byte, cnt)[0] for cnt in shortest_paths(0) for byte in range(256)}
