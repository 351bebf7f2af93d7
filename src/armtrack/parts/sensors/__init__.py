"""The sensor stage of the sampled loop: encoders (resolution, noise, delay of k samples)."""

from armtrack.parts.sensors.encoder import Encoder, EncoderBatch, EncoderRun, SensorRun

__all__ = ["Encoder", "EncoderBatch", "EncoderRun", "SensorRun"]
