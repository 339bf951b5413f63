"""Evaluation (layer 9, above everything it scores): metrics, `ego_pose evaluate-kinematic`,
`evaluate-policy` and `evaluate`, the tables, `ego_pose run` and `bench`, videos."""
