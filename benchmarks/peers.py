"""The bench's peers: one FRS step as a sparse matrix-vector product, the matrix's structure
tabulated once on the device (`matrix.triplets`) and its values rebuilt from the step's box
probabilities: scipy CSR (matrix built beforehand, not timed) and torch CSR (values rebuilt on
each call, CPU or CUDA). scipy and torch are imported only by the peer that needs them."""
import statistics
import warnings

import numpy as np

from benchmarks import matrix
from benchmarks.timing import timed
from warpfrs.engine import Engine


def transition_triplets(engine: Engine) -> dict:
    """The step's matrix structure on the host: rows, cols, mapping weights, inputs (int/float arrays)."""
    wp, dev = engine.wp, engine.device
    n = engine.grid.size
    count = wp.zeros(1, dtype=wp.int32, device=dev)
    none_i = wp.empty(0, dtype=wp.int32, device=dev)
    none_f = wp.empty(0, dtype=wp.float32, device=dev)
    wp.launch(matrix.triplets, dim=n, inputs=[engine.lattice, engine.inputs.size, count, 0, none_i, none_i, none_f,
                                             none_i], device=dev)
    nnz = int(count.numpy()[0])
    out = {name: wp.empty(nnz, dtype=dtype, device=dev)
           for name, dtype in (("rows", wp.int32), ("cols", wp.int32), ("weights", wp.float32), ("inputs", wp.int32))}
    count.zero_()
    wp.launch(matrix.triplets, dim=n, inputs=[engine.lattice, engine.inputs.size, count, 1, out["rows"], out["cols"],
                                             out["weights"], out["inputs"]], device=dev)
    return {name: arr.numpy() for name, arr in out.items()}


def matrix_values(t: dict, q_k: np.ndarray, z: np.ndarray, nvel: int, xp=np):
    """Entry values weight * q(u) / Z(source velocity cell) (1 on stuck diagonals), NumPy or torch."""
    u = t["inputs"]
    scale = q_k[xp.clip(u, 0, None)] / z[t["cols"] % nvel]
    return t["weights"] * xp.where(u >= 0, scale, xp.ones_like(scale))


def scipy_peer(t: dict, q_k: np.ndarray, z: np.ndarray, n: int, nvel: int):
    """A scipy CSR matrix of one step."""
    import scipy.sparse as sp

    values = matrix_values(t, q_k, z, nvel).astype(np.float32)
    return sp.csr_matrix((values, (t["rows"], t["cols"])), shape=(n, n), dtype=np.float32)


def peer_normaliser(engine: Engine, q_k: np.ndarray) -> np.ndarray:
    """Z per velocity cell of one step (box probabilities q_k), on the host, for the peers' matrices."""
    return (engine.admissible_table() * q_k[None, None, :]).sum(axis=2).ravel().astype(np.float32)


def time_torch_peer(t: dict, engine: Engine, q_k: np.ndarray, x: np.ndarray, where: str, repeat: int) -> tuple:
    """(median ms, result) of the torch CSR step (`torch_peer`) on `where` ("cpu" or "cuda")."""
    import torch

    grid = engine.grid
    step = torch_peer(t, grid.size, grid.vx.n * grid.vy.n, where)
    qt, zt, xt = (torch.as_tensor(v, device=where) for v in (q_k, peer_normaliser(engine, q_k), x))
    step(qt, zt, xt)
    sync = torch.cuda.synchronize if where == "cuda" else (lambda: None)
    return statistics.median(timed(lambda: step(qt, zt, xt), repeat, sync)), step(qt, zt, xt).cpu().numpy()


def torch_peer(t: dict, n: int, nvel: int, device: str):
    """A closure: one step as torch CSR matrix-vector product, the values rebuilt from q each call."""
    import torch

    order = np.lexsort((t["cols"], t["rows"]))
    rows = torch.as_tensor(t["rows"][order].astype(np.int64))
    crow = torch.zeros(n + 1, dtype=torch.int64)
    crow[1:] = torch.cumsum(torch.bincount(rows, minlength=n), 0)
    tt = {k: torch.as_tensor(v[order].astype(np.int64 if v.dtype.kind == "i" else np.float32), device=device)
          for k, v in t.items()}
    crow, col = crow.to(device), tt["cols"]

    def step(q_k, z, x):
        values = matrix_values(tt, q_k, z, nvel, xp=torch)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch flags sparse CSR as beta
            return torch.sparse_csr_tensor(crow, col, values, size=(n, n)) @ x

    return step
