//! (to be written) ONNX policies and dynamic batching.
