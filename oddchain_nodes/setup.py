from setuptools import find_packages, setup

package_name = 'oddchain_nodes'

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
    description='Vertex controller node, launcher, scenarios and CLI of the emulated odd chain',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'oddchain = oddchain_nodes.cli:console_main',
            'vertex = oddchain_nodes.vertex_node:main',
        ],
    },
)
