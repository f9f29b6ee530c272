"""Networks: the IMPALA torso and the predictor, policy and critic heads."""
