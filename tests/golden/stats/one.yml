chamfer_distances:
- - 0.5
- - 0.75
mean:
- 0.5
- 0.75
quantile:
- - 0.5
  - 0.75
- - 0.5
  - 0.75
- - 0.5
  - 0.75
std:
- .nan
- .nan
