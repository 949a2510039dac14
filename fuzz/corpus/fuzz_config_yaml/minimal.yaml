mode: optical_flow
firmware:
  type: px4
