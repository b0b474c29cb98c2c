from setuptools import find_packages, setup

package_name = 'sim_bridge'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='oddchain',
    maintainer_email='oddchain@example.invalid',
    description='Physics engine and bridge node of the emulated odd chain',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'bridge = sim_bridge.bridge_node:main',
        ],
    },
)
