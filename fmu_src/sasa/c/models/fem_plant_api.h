/* The finite-element SasaPlant's functions (fem_plant.c), called by plant.c when
 * discretisation = fem. */
#ifndef SASA_FEM_PLANT_API_H
#define SASA_FEM_PLANT_API_H

#include "galerkin.h"
#include "sasa_model.h"

/* build the modal model, step matrices and output maps; the initial state and outputs: status */
int sasa_fem_plant_build(ModelInstance *inst, const SasaParams *p);
/* one communication step of h [s] (state unchanged unless SASA_OK): status */
int sasa_fem_plant_step(ModelInstance *inst, double t, double h);
/* the outputs of the current state */
void sasa_fem_plant_publish(ModelInstance *inst);

#endif
