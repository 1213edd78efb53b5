/* app.c - the app layer's entry point: the controller needs no task of its own. */
#include "app.h"
#include "FreeRTOS.h"
#include "task.h"

void appMain(void)
{
    while (1)
        vTaskDelay(M2T(2000));
}
