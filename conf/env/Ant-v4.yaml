# MuJoCo Ant-v4 (gymnasium). State the env version beside every result.
name: Ant-v4
