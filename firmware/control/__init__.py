"""The paper's control laws and the robot's estimators as pure code: no ports, no clock, no
threads. Time steps are arguments; state lives in small objects the caller owns."""
