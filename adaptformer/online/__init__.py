"""Online fine-tuning with hindsight replay (`adaptformer finetune`, docs/online.md)."""
