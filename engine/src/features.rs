//! (to be written) The model's input: planes built from an observation, shared by the server and the trainer.
