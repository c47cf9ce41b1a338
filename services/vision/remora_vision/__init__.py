"""remora_vision: the vision process of remora's graph and its SITL camera.

    python -m remora_vision          camera (V4L2 / video / images / shared memory) -> ArUco ->
                                     MarkerMeasurement on remora/<ns>/marker
    python -m remora_vision.render   GroundTruth -> rendered camera frames on remora/<ns>/camera_frame

The algorithms are plain modules that never read a clock or a port (``detector``, ``render``'s
``Renderer``, ``calibration``, ``layout``); ``service`` and ``render.main`` are the glue. The
shared-memory ports come from the project's own extension module ``remora_vision._bus``
(PyO3 over remora-bus/remora-msgs; see pyext/).
"""

__version__ = "0.1.0"
