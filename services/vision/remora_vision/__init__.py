"""remora_vision: the vision process of remora's graph and its SITL camera.

    python -m remora_vision          camera (V4L2 / video / images / shared memory) -> ArUco ->
                                     MarkerMeasurement on remora/<ns>/marker
    python -m remora_vision.render   GroundTruth -> rendered camera frames on remora/<ns>/camera_frame

The algorithms are plain modules that never read a clock or a port (``detector``, ``render``'s
``Renderer``, ``calibration``, ``layout``); ``service`` and ``render.main`` are the glue. The
shared-memory ports come from the project's own extension module ``remora_vision._bus``
(PyO3 over remora-bus/remora-msgs; see pyext/).
"""

import os

# One thread for numpy's BLAS: its worker threads spin-wait after every small matrix product, and
# at 30 frames/s that spinning took a whole core (measured: the render camera at 120 % of one
# core with the default pool, 19 % with one thread). Set before numpy is first imported; an
# explicit setting in the environment wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
del _var

__version__ = "0.1.0"
