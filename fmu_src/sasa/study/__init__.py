"""The paper's application, over the engine and the FMUs: the main job, its report and figures,
the monolithic reference simulation, the standard closed loops, and the stability study."""
