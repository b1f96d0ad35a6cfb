"""Episodes as a LeRobot v3 dataset: capture (`capture`, `frames`), write (`writer`, `video`),
read back (`reader`), replay a twin episode from its sidecar (`replay`); layout in `meta`."""
