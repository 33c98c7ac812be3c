"""Static point clouds of a build-masks run: D_t^S from the stage cache, fusion, the record in OUT."""
