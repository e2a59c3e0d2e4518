import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # cpp_tools
torch.set_num_threads(1)
DATA = os.environ.get("UPE_DATA", os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data"))
